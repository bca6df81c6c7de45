"""The test suite, a package mirroring the source: ``tests.hardware.test_engine`` tests
``gaitdeck.hardware.engine``, and the code the tests share is ``tests.support``.

pytest's default import mode (prepend) puts the folder above the top package, the repository,
on ``sys.path``, so ``tests.support`` imports the same from a fresh clone as here.
"""
