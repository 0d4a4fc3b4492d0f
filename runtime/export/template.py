"""The export's C, Makefile and XML text lives in runtime/export/templates/*.in (package data);
`fill` substitutes the computed pieces and fails loudly on a missing or an unused name.

A placeholder is `${name}` (name: [A-Za-z_][A-Za-z0-9_]*); C and XML use no `$`, and the
Makefile's `$(CC)`, `$@`, `$<` stay as they are (a `$` followed by neither a letter, `_`, `{`
nor `$` is literal text). `$name` without braces, `$$` and a malformed `${` are refused, so a
typo cannot pass as text.
"""

from __future__ import annotations

import string
from importlib.resources import files


class _Template(string.Template):
    delimiter = "$"
    pattern = r"""
    \$(?:
      (?P<escaped>(?!))                         # no escape: `$$` is refused (below)
    | (?P<named>(?!))                           # no bare `$name`: refused (below)
    | \{(?P<braced>[A-Za-z_][A-Za-z0-9_]*)\}    # ${name}
    | (?P<invalid>(?=[A-Za-z_{$]))              # `$name`, a malformed `${`, `$$`
    )
    """


def template_text(name: str) -> str:
    """The text of runtime/export/templates/<name>."""
    return (files("axbeam.runtime.export") / "templates" / name).read_text(encoding="utf-8")


def fill(name: str, **values) -> str:
    """templates/<name> with each `${key}` replaced by str(values[key]). KeyError when the
    template names a key that is not given, or a given key is not in the template; ValueError
    on a placeholder that is not `${name}`."""
    t = _Template(template_text(name))
    for mo in t.pattern.finditer(t.template):
        if mo.group("invalid") is not None:
            line = t.template.count("\n", 0, mo.start()) + 1
            text = t.template[mo.start() : mo.start() + 20].split("\n")[0]
            raise ValueError(f"template {name}, line {line}: a placeholder must be ${{name}}: {text!r}")
    used = set(t.get_identifiers())
    missing, unused = sorted(used - set(values)), sorted(set(values) - used)
    if missing or unused:
        raise KeyError(f"template {name}: missing {missing}, unused {unused}")
    return t.substitute(values)
