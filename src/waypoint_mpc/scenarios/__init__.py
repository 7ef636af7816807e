"""Built-in scenarios (docs/scenarios.md), shipped as YAML in the scenario-file format."""
