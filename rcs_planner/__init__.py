"""Safe open-loop planning among moving obstacles with relevant constraint sensitivity."""
