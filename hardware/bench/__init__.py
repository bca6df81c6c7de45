"""The robot side's benchmarks: the bridge's timing and push latency (``bridge``), the bridge
under a network flood (``flood``) and one emulated bus tick (``bus``). ``gaitdeck bench
--bridge`` / ``--flood`` run the first two; only the benchmarks import them."""
