"""The one domain error of the contract."""
from __future__ import annotations


class ContractError(ValueError):
    """Input that breaks the interface contract: the message names the bad value.

    Subclasses ``ValueError`` so callers that already catch bad values keep working.
    """
