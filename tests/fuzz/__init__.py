"""A seeded fuzz campaign over the hexaid CLI (issue 14).

Cases mutate every real log in ``../shared/data/real`` and every sample flight of
``data/samples`` (truncation anywhere, bit flips, zeroed / duplicated / random blocks,
random files, wrong extensions), odd load cells, vehicle files, option values and output
paths, and run ``hexaid info | ident | replay | tau | report`` in-process through
:func:`hexaid.cli.main`.  Each case checks:

* exit code 0, 1 or 2 -- never 3 (internal error), never a traceback;
* finished within the time limit, peak memory below the limit;
* every input file unchanged (SHA-256 before and after) and still there;
* nothing partial left (no temporary file; after exit 2 no new file at all);
* an exit-2 message is one line naming a file or an option.

Run the campaign (docs/reliability.md)::

    python -m tests.fuzz --cases 10000 --seed 0 --jobs 2 --log fuzz.jsonl

The test suite runs a few hundred cases (``tests/test_fuzz.py``).
"""

from .cases import Case, make_case, sources
from .runner import Outcome, run_case

__all__ = ["Case", "make_case", "sources", "Outcome", "run_case"]
