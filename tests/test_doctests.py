"""The examples in the docstrings of src/kinskel run as doctests (those that need files or take long are
marked ``+SKIP`` where they are written)."""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

import kinskel

PACKAGE = Path(kinskel.__file__).parent
MODULES = sorted(".".join(("kinskel", *path.relative_to(PACKAGE).with_suffix("").parts))
                 .removesuffix(".__init__")
                 for path in PACKAGE.rglob("*.py")
                 if path.name != "__main__.py" and ">>>" in path.read_text(encoding="utf-8"))
"""The modules with examples (found in their text, so that none is imported to find out)."""


def test_some_modules_have_examples():
    assert "kinskel.params" in MODULES and "kinskel.synth" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, capsys):
    module = importlib.import_module(name)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in doctest.DocTestFinder().find(module, name):
        runner.run(test)
    failed, attempted = runner.summarize(verbose=False)
    assert failed == 0, capsys.readouterr().out
