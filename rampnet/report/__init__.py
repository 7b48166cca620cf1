"""``rampnet report``: a results folder (of ``compare`` or ``launch``) as one self-contained HTML
page and a markdown file, with a verdict, tables and figures. It reads files; it never simulates.
"""

from rampnet.report.page import write_report
from rampnet.report.verdict import verdict

__all__ = ["verdict", "write_report"]
