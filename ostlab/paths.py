"""Where the files ostlab carries are, installed or in a source tree (SPEC.md R2250-R2252).

An installed ostlab (a wheel) holds the vector corpus, the example files, the documents and the
schemas as package data under its own folder (``ostlab/vectors``, ``ostlab/examples``,
``ostlab/spec``); a source tree holds the same files in its ``vectors/``, ``examples/`` and
``spec/`` beside the ``ostlab/`` folder.  These functions find them either way, the installed copy
first, and import nothing else of ostlab (R1950: the CLI's start stays light).

>>> get_vectors_dir().joinpath("MANIFEST.json").is_file()
True
>>> get_examples_dir().joinpath("problem.json").is_file()
True
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["get_vectors_dir", "get_examples_dir", "get_spec_dir", "get_source_tree"]

#: the folder of the ``ostlab`` package (``site-packages/ostlab`` installed, ``<tree>/ostlab`` in a source tree)
PACKAGE_DIR = Path(__file__).resolve().parent

def _get_data_dir(name: str, marker: str) -> Path | None:
    """R2250: the folder ``name`` holding ``marker``: the installed package's copy, else the source tree's."""
    for folder in (PACKAGE_DIR / name, PACKAGE_DIR.parent / name):
        if (folder / marker).is_file():
            return folder
    return None


def get_vectors_dir() -> Path | None:
    """R2250: the vector corpus this ostlab carries (a folder with ``MANIFEST.json``), or None."""
    return _get_data_dir("vectors", "MANIFEST.json")


def get_examples_dir() -> Path | None:
    """R2252: the folder of the example input files this ostlab carries, or None."""
    return _get_data_dir("examples", "problem.json")


def get_spec_dir() -> Path:
    """R2250: the folder of the documents (SPEC.md, TRACE.md, CONFORMANCE.md) and schemas ostlab reads:
    the ``ostlab.spec`` package's own folder."""
    from . import spec

    return Path(spec.__file__).resolve().parent


def get_source_tree() -> Path | None:
    """The source tree this ostlab runs from (a folder with ``pyproject.toml`` and ``spec/SPEC.md``), or
    None for an installed ostlab."""
    root = PACKAGE_DIR.parent
    if (root / "pyproject.toml").is_file() and get_spec_dir() == root / "spec":
        return root
    return None
