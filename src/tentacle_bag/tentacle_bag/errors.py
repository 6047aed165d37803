"""The one error of the bag tools."""
from __future__ import annotations

from tentacle_msgs_py.errors import ContractError


class BagError(ContractError):
    """A bag that cannot be read, written or analysed as asked; the message says which and why.

    A :class:`~tentacle_msgs_py.errors.ContractError` (hence a ValueError), so ``run_node``
    turns it into exit code 2 and the ``tentacle bag`` commands into a one-line error.
    """
