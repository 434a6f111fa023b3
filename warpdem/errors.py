"""Exceptions with messages a user can act on."""


class ConfigError(ValueError):
    """Bad input: one line per problem, each naming the key, the value and what is allowed."""

    def __init__(self, problems):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class SimulationError(RuntimeError):
    """The run cannot go on (capacity overflow, instability); the message names the setting to change."""

    def __init__(self, problems, step=None):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        self.step = step
        where = f" (at step {step})" if step is not None else ""
        super().__init__(f"simulation stopped{where}:\n" + "\n".join("  - " + p for p in self.problems))
