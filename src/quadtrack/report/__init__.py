"""Self-contained HTML reports of studies, campaigns and benches (``quadtrack report DIR``,
``--html``)."""

from quadtrack.report.html import write_report

__all__ = ["write_report"]
