"""``gaitdeck bench``: the benchmarks of the analysis (``analysis``, which also runs the command),
the dashboard in a real browser (``dashboard``), the dashboard walking on a loaded machine
(``load``), and the headless Chromium driver they and the browser tests share (``browser``).
They need the ``bench`` extra; only ``gaitdeck bench`` imports them."""
