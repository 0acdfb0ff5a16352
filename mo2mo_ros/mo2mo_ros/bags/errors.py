"""The one error of the bag package."""


class BagError(ValueError):
    """A bag that cannot be read or written as asked; the message says why."""
