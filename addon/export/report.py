"""The export's warnings: each distinct one once, in order, and grouped ones (one setting
on many objects) as one line naming the first few owners and counting the rest."""
from __future__ import annotations

GROUP_NAMES = 3           # a grouped warning names this many owners, then counts the rest


class Warnings(list):
    """Collects each distinct warning once, in order. `group(kind, name, text)` gathers
    one warning about many owners (the same setting on 500 objects): `flush()` gives it
    as one line naming the first few and counting the rest."""

    def __init__(self, sink=None):
        super().__init__()
        self._seen = set()
        self._sink = sink
        self._groups = {}

    def __call__(self, msg: str) -> None:
        if msg not in self._seen:
            self._seen.add(msg)
            self.append(msg)
            if self._sink is not None:
                self._sink(msg)

    def group(self, kind: str, name: str, text: str) -> None:
        names = self._groups.setdefault((kind, text), {})
        names[name] = None                    # a dict keeps the first-seen order

    def flush(self) -> None:
        for (kind, text), names in self._groups.items():
            self(f"{owners(kind, list(names))}: {text}")
        self._groups.clear()


def owners(kind: str, names: list) -> str:
    """"object 'a'" or "objects 'a', 'b', 'c' and 497 more"."""
    shown = ", ".join(f"'{n}'" for n in names[:GROUP_NAMES])
    if len(names) == 1:
        return f"{kind} {shown}"
    more = f" and {len(names) - GROUP_NAMES} more" if len(names) > GROUP_NAMES else ""
    return f"{kind}s {shown}{more}"


def grouped(warn, kind: str, name: str, text: str) -> None:
    """One warning about `kind` `name` that `warn` gathers with the others of the same
    text when it can (the export's collector), else says at once."""
    group = getattr(warn, "group", None)
    if group is not None:
        group(kind, name, text)
    else:
        warn(f"{kind} '{name}': {text}")
