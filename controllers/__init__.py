"""Pure control laws (numpy only). The tracking controllers arrive with the execution issue."""

__all__: list[str] = []
