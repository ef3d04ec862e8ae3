"""The one registry of identification methods: names, what each runs, the default.

Pure Python (no rclpy). ``identify(method=...)``, the ``identify`` and ``study`` CLIs and the
calibration node's ``method`` parameter all take their choices from here.
"""

from __future__ import annotations

#: method -> one-line description (help texts).
DESCRIPTIONS = {
    'nlr': 'nonlinear regression (paper III.B)',
    'iterative': "the paper's E_G iteration (III.A), home only",
    'both': 'both, nlr adopted',
}
METHODS = tuple(DESCRIPTIONS)
DEFAULT_METHOD = 'nlr'
#: The single methods, and what each method name runs (the first one is adopted).
SINGLE = ('nlr', 'iterative')
RUNS = {'nlr': ('nlr',), 'iterative': ('iterative',), 'both': ('nlr', 'iterative')}
#: The parameter set the iterative method identifies whatever the requested one (E_G is 2-D).
ITERATIVE_SET = 'home'


def check(method: str) -> str:
    """``method`` when it is registered; ValueError with the known names otherwise."""
    if method not in RUNS:
        raise ValueError(f'method must be one of {", ".join(METHODS)}, got {method!r}')
    return method


def help_text() -> str:
    """'nlr: ...; iterative: ...; both: ...' for a CLI's --help or a parameter description."""
    return '; '.join(f'{k}: {v}' for k, v in DESCRIPTIONS.items())
