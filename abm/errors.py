"""The one exception users see for bad input: a one-line message naming key, value and allowed range."""


class ConfigError(ValueError):
    """Bad configuration value; str(exc) is a single line: '<key>=<value>: <what is allowed>'."""

    def __init__(self, key: str, value, allowed: str):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(f"{key}={value!r} is invalid: {allowed}")
