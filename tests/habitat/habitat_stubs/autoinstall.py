"""Importing this installs the stand-ins (:func:`habitat_stubs.install`): for habitat's worker processes in
tests, which import habitat without the test's own setup (run.train's ``preload``, forkserver preload)."""

from habitat_stubs import install

install()
