"""Built-in scenarios (SCENARIOS.md), shipped as YAML in the scenario-file format."""
