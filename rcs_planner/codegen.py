"""Compiled NLP functions: CasADi C code built with the system's C compiler, cached on disk.

:class:`CompiledNlp` hashes the NLP of a problem structure. If a shared library for that
hash is in the cache folder it is used at once; otherwise a separate process generates
the C code of Ipopt's functions (objective, constraints and their derivatives), compiles
it and moves the library into place. Until then the caller keeps using the interpreted
functions, so a cold build never stalls a solve.

Run as ``python -m rcs_planner.codegen IN.casadi OUT.so [--flags ...]`` it performs one
build (this is what the background process does).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca

DEFAULT_FLAGS = ("-O1",)


def cache_dir() -> Path:
    """The cache folder: ``$RCS_PLANNER_CACHE``, else ``$XDG_CACHE_HOME/rcs_planner`` or ``~/.cache/rcs_planner``."""
    env = os.environ.get("RCS_PLANNER_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rcs_planner"


def compiler() -> str | None:
    """The C compiler to use (``$CC`` or gcc/cc on the PATH), or None if there is none."""
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


class CompiledNlp:
    """A compiled version of one NLP, built in the background and cached by its hash."""

    def __init__(self, nlp: dict, flags: tuple[str, ...] = DEFAULT_FLAGS, folder: Path | None = None) -> None:
        function = ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])
        text = function.serialize()
        digest = hashlib.sha1((text + " ".join(flags) + ca.__version__).encode()).hexdigest()[:20]
        self.folder = Path(folder) if folder is not None else cache_dir()
        self.library = self.folder / f"nlp_{digest}.so"
        self.error: str | None = None
        self._process: subprocess.Popen | None = None
        self._log: Path | None = None
        if self.library.exists():
            return
        cc = compiler()
        if cc is None:
            self.error = "no C compiler found (set CC)"
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        source = self.folder / f"nlp_{digest}.casadi"
        tmp = source.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, source)
        self._log = self.folder / f"nlp_{digest}.log"
        with open(self._log, "w") as log:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "rcs_planner.codegen", str(source), str(self.library), "--cc", cc,
                 f"--flags={' '.join(flags)}"],
                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            )

    def ready(self) -> bool:
        """True when the compiled library exists (polls the background build)."""
        if self.library.exists():
            return True
        if self._process is not None and self._process.poll() is not None:
            if self._process.returncode != 0 and self.error is None:
                tail = self._log.read_text()[-400:] if self._log and self._log.exists() else ""
                self.error = f"build failed with exit code {self._process.returncode}: {tail}"
        return False

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the build ends (or ``timeout`` seconds pass); True if the library is ready."""
        if self._process is not None:
            try:
                self._process.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                return False
        return self.ready()

    def close(self) -> None:
        """Stop a build still running."""
        if self._process is not None and self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()


def build(source: Path, library: Path, cc: str, flags: list[str]) -> None:
    """Generate and compile Ipopt's functions for the serialized NLP in ``source``."""
    function = ca.Function.deserialize(Path(source).read_text())
    solver = ca.nlpsol("rcs_nlp", "ipopt", function, {"ipopt.print_level": 0, "print_time": False,
                                                       "ipopt.sb": "yes"})
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            solver.generate_dependencies("rcs_nlp.c")
        finally:
            os.chdir(cwd)
        out = Path(tmp) / "rcs_nlp.so"
        subprocess.run([cc, "-fPIC", "-shared", *flags, str(Path(tmp) / "rcs_nlp.c"), "-o", str(out), "-lm"],
                       check=True)
        partial = library.with_suffix(f".{os.getpid()}.part")
        shutil.copyfile(out, partial)
        os.replace(partial, library)
    Path(source).unlink(missing_ok=True)


def main(argv: list[str] | None = None) -> int:
    """Build one compiled NLP library (the background process)."""
    parser = argparse.ArgumentParser(prog="python -m rcs_planner.codegen")
    parser.add_argument("source", type=Path)
    parser.add_argument("library", type=Path)
    parser.add_argument("--cc", default=compiler() or "gcc")
    parser.add_argument("--flags", default=" ".join(DEFAULT_FLAGS), help="compiler flags, one string")
    args = parser.parse_args(argv)
    build(args.source, args.library, args.cc, args.flags.split())
    return 0


if __name__ == "__main__":
    sys.exit(main())
