"""The stirring experiment: the typed scenario, its stages and measurements."""
