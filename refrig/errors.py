"""Errors raised by refrig."""


class ValidRegionError(ValueError):
    """The plant left the region where its model holds.

    Raised, with the cause in the message, when a heat-exchanger zone would vanish (superheat
    lost, no subcooling), when a state leaves the property fits, or when an input or disturbance
    is not finite or outside its allowed range. Deriving from ValueError lets the CLI report it
    as a user-facing error.
    """


class CacheWarning(RuntimeWarning):
    """A cached artefact (compiled code, property fits) was missing or unusable and is rebuilt."""
