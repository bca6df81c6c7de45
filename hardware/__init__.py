"""The robot side: the bridge process, its servo / simulation backends and the client."""
