"""``rampnet dashboard``: the operator's live view of a running deployment, read-only.

It joins the bus with a session that can only listen and ask (:mod:`.readonly`), folds every
message into per-step rows with their history (:mod:`.state`, fed by :mod:`.reader`) and serves
one page (:mod:`.app`, Starlette with server-sent events; the page is :file:`static/`), which
updates within a second of each control step.
"""

from rampnet.dashboard.config import DashboardConfig, parse_bind
from rampnet.dashboard.server import serve_dashboard

__all__ = ["DashboardConfig", "parse_bind", "serve_dashboard"]
