"""What several test modules share: test doubles, input writers, the CLI runner. Test modules import from
here, never from each other (``tests/`` is on ``sys.path`` through ``tests/conftest.py``)."""
