"""Fully qualified ROS names as one node sees another's (pure: no rclpy).

``resolve('/robot1', 'fivebar_driver')`` is ``/robot1/fivebar_driver``; a node's private name
``~/home`` seen from elsewhere is ``<its fqn>/home``.
"""

from __future__ import annotations


def resolve(namespace: str, name: str) -> str:
    """Fully qualified name of ``name`` relative to ``namespace`` (absolute names as given)."""
    if name.startswith('/'):
        return '/' + name.strip('/')
    return f'{namespace.rstrip("/")}/{name.strip("/")}'


def parent(fqn: str) -> str:
    return fqn.rsplit('/', 1)[0] or '/'


def private(fqn: str, name: str) -> str:
    """A node's private name (``~/x``) as seen from another node: ``<fqn>/x``."""
    return f'{fqn}/{name[2:]}' if name.startswith('~/') else resolve(parent(fqn), name)
