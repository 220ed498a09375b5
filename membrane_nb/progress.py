"""Progress bars for runs: the engine reports progress through a callback, this draws it."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator


@contextlib.contextmanager
def bar(desc: str, enabled: bool = True, unit: str = "step") -> Iterator[Callable[[int, int], None] | None]:
    """A tqdm bar over steps (or other ``unit``) as a ``progress(step, end)`` callback (None when not ``enabled``).

    The bar is closed when the block ends, also on an error or Ctrl-C, so that its line is
    cleared before a message is printed.
    """
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    state: dict = {}

    def update(step: int, end: int) -> None:
        if "bar" not in state:
            state["bar"] = tqdm(total=end, initial=step, unit=unit, desc=desc, leave=False)
        b = state["bar"]
        b.update(step - b.n)

    try:
        yield update
    finally:
        if "bar" in state:
            state["bar"].close()
