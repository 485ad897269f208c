"""``python -m ostlab``."""

from .cli import main

main()
