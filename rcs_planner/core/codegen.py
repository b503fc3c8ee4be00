"""Compiled CasADi functions: C code built with the system's C compiler, cached on disk.

:class:`CompiledNlp` hashes the NLP of a problem structure (for Ipopt) and
:class:`CompiledFunctions` a set of named functions (the SQP solver's small interval and
member functions). If a shared library for that hash is in the cache folder it is used at
once; otherwise a separate process (its own process group, so that :meth:`close` stops the
compiler too) generates the C code, compiles it and moves the library into place. Until
then the caller keeps using the interpreted functions, so a cold build never stalls a
solve.

Run as ``python -m rcs_planner.core.codegen IN OUT.so [--kind nlp|functions] [--flags ...]`` it
performs one build (this is what the background process does).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import os
import shutil
import signal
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


class _Build:
    """A library built in the background from a serialized source, cached by its hash."""

    def __init__(self, kind: str, text: str, flags: tuple[str, ...], folder: Path | None) -> None:
        digest = hashlib.sha1((kind + text + " ".join(flags) + ca.__version__).encode()).hexdigest()[:20]
        self.folder = Path(folder) if folder is not None else cache_dir()
        self.library = self.folder / f"{kind}_{digest}.so"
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
        source = self.folder / f"{kind}_{digest}.src"
        tmp = source.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, source)
        self._log = self.folder / f"{kind}_{digest}.log"
        with open(self._log, "w") as log:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "rcs_planner.core.codegen", str(source), str(self.library), "--kind", kind,
                 "--cc", cc, f"--flags={' '.join(flags)}"],
                stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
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

    def close(self, timeout: float = 5.0) -> None:
        """Stop a build still running, the compiler included: SIGTERM to the build's process group, then
        SIGKILL to whatever is left in it, each followed by a wait of at most ``timeout`` seconds."""
        process = self._process
        if process is None or process.poll() == 0:  # no build, or one that ended with its compiler
            return
        group = process.pid  # the build leads a process group of its own (start_new_session)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if not _group_alive(group):
                return
            with contextlib.suppress(ProcessLookupError):  # it ended meanwhile
                os.killpg(group, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(timeout=timeout)


def _group_alive(group: int) -> bool:
    """Whether the process group ``group`` still has a member."""
    try:
        os.killpg(group, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a member this process may not signal: not one of the build's
        return False
    return True


class CompiledNlp(_Build):
    """A compiled version of one NLP (Ipopt's functions), built in the background and cached by its hash."""

    def __init__(self, nlp: dict, flags: tuple[str, ...] = DEFAULT_FLAGS, folder: Path | None = None) -> None:
        function = ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])
        super().__init__("nlp", function.serialize(), tuple(flags), folder)


class CompiledFunctions(_Build):
    """Compiled versions of named CasADi functions, built in the background and cached by their hash."""

    def __init__(self, functions: dict[str, ca.Function], flags: tuple[str, ...] = ("-O2",),
                 folder: Path | None = None) -> None:
        self.names = sorted(functions)
        text = json.dumps({name: functions[name].serialize() for name in self.names}, sort_keys=True)
        super().__init__("functions", text, tuple(flags), folder)

    def load(self) -> dict[str, ca.Function]:
        """The compiled functions by name (call when :meth:`ready`)."""
        return {name: ca.external(name, str(self.library)) for name in self.names}


class UsesCompiled:
    """The compiled-functions status of a solver that holds ``_compiled`` (a build or None) and
    ``_compiled_active`` (True once the solver uses the compiled functions)."""

    _compiled: _Build | None
    _compiled_active: bool

    @property
    def codegen_status(self) -> str:
        """``off``, ``building``, ``ready``, ``active`` or ``failed: reason`` for the compiled functions."""
        if self._compiled is None:
            return "off"
        if self._compiled_active:
            return "active"
        if self._compiled.ready():
            return "ready"
        return f"failed: {self._compiled.error}" if self._compiled.error else "building"

    def wait_for_codegen(self, timeout: float | None = None) -> bool:
        """Block until the compiled functions are built (or ``timeout``); True when they will be used."""
        return self._compiled is not None and self._compiled.wait(timeout)

    def close(self) -> None:
        """Stop a compiled-code build still running in the background."""
        if self._compiled is not None:
            self._compiled.close()


def build(source: Path, library: Path, cc: str, flags: list[str], kind: str = "nlp") -> None:
    """Generate and compile the C code of ``source``: Ipopt's functions of a serialized NLP
    (``kind`` nlp) or a JSON map of serialized functions (``kind`` functions)."""
    text = Path(source).read_text()
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            if kind == "nlp":
                solver = ca.nlpsol("rcs_nlp", "ipopt", ca.Function.deserialize(text),
                                   {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
                solver.generate_dependencies("rcs_nlp.c")
            else:
                gen = ca.CodeGenerator("rcs_nlp.c", {"with_header": False})
                for serialized in json.loads(text).values():
                    gen.add(ca.Function.deserialize(serialized))
                gen.generate()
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
    parser = argparse.ArgumentParser(prog="python -m rcs_planner.core.codegen")
    parser.add_argument("source", type=Path)
    parser.add_argument("library", type=Path)
    parser.add_argument("--kind", choices=("nlp", "functions"), default="nlp")
    parser.add_argument("--cc", default=compiler() or "gcc")
    parser.add_argument("--flags", default=" ".join(DEFAULT_FLAGS), help="compiler flags, one string")
    args = parser.parse_args(argv)
    build(args.source, args.library, args.cc, args.flags.split(), args.kind)
    return 0


if __name__ == "__main__":
    sys.exit(main())
