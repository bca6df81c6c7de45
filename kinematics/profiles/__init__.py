"""The shipped robot profiles (YAML); charli2.yaml is the default."""
