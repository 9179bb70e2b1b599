"""Generated tables in Markdown documents: what ``fuzzyjax report DOC`` does.

A document marks each generated block with a pair of HTML comments (invisible when rendered)::

    <!-- table: results/compare/summary -->
    ...generated: one provenance line, a blank line, the table...
    <!-- end table -->

The marker names ``FOLDER/NAME``: a results folder (relative to the root, by default the working
directory) and one of its tables. ``NAME`` is a table the run wrote to ``FOLDER/tables/NAME.md``
(listed in its ``run.json``, :mod:`fuzzyjax.provenance`) or ``figures``, the links to the run's
figures (relative to the document). The tables of each protocol are :data:`TABLES`. Every block
starts with the run's :func:`fuzzyjax.provenance.provenance_line`. Regeneration replaces only
what lies between the markers, so it is idempotent; :func:`update` with ``check=True`` only
reports the blocks that would change.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from fuzzyjax.provenance import RUN_FILE, provenance_line
from fuzzyjax.provenance import TABLES as TABLE_DIR

FIGURES = "figures"
#: The tables each protocol writes, by ``run.json``'s ``protocol`` (``figures`` besides, for all).
TABLES = {
    "fewshot": ("fewshot", "paired"),
    "compare": ("summary", "paired", "axes", "depth", "selection"),
    "intervals": ("intervals",),
    "partner": ("test", "paired", "validation", "tuning", "trajectory"),
    "partner_study": ("study", "study_paired", "study_points"),
}
#: The command that makes each protocol's results, its default output folder and the key of that folder.
COMMANDS = {
    "fewshot": ("fuzzyjax sweep configs/fewshot.yaml", "results/fewshot", "sweep.output"),
    "compare": ("fuzzyjax compare configs/compare.yaml", "results/compare", "output"),
    "intervals": ("fuzzyjax intervals configs/intervals.yaml", "results/intervals", "output"),
    "partner": ("fuzzyjax partner configs/partner.yaml", "results/partner", "output"),
    "partner_study": ("fuzzyjax study configs/partner_study.yaml", "results/partner_study", "output"),
}
_OPEN = re.compile(r"<!-- table: (?P<ref>\S+) -->")
_BLOCK = re.compile(r"(?P<open><!-- table: (?P<ref>\S+) -->\n)(?P<body>.*?)(?P<close><!-- end table -->)", re.S)


def _protocol_of(folder: str, name: str) -> str | None:
    """The protocol whose results ``folder`` should hold, judged by the table ``name`` when only
    one protocol has it, else by the folder's name (``results/compare_causal``: compare)."""
    owners = [p for p, names in TABLES.items() if name in names]
    if len(owners) == 1:
        return owners[0]
    base = Path(folder).name
    return next((p for p in COMMANDS if base.startswith(p)), None)


def make_command(folder: str, name: str) -> str:
    """The command line that writes ``folder``'s results (table ``name``), as far as it can be told."""
    protocol = _protocol_of(folder, name)
    if protocol is None:
        return f"fuzzyjax sweep|compare|intervals|partner|study CONFIG --set output={folder}"
    command, default, key = COMMANDS[protocol]
    return command if Path(folder) == Path(default) else f"{command} --set {key}={folder}"


def _run(folder: str, name: str, root: Path) -> dict:
    path = root / folder / RUN_FILE
    if not path.is_file():
        what = "results not found" if not (root / folder).is_dir() else f"no {RUN_FILE}, so no finished run"
        raise ValueError(f"{folder}: {what}; make them with `{make_command(folder, name)}`")
    return json.loads(path.read_text())


def render(ref: str, root: Path, doc_dir: Path) -> str:
    """The body of the block ``ref`` (``FOLDER/NAME``): the provenance line, a blank line, the
    table (or the figure links) and a blank line. ``ValueError`` (one line) when the results
    are missing, naming the folder and the command that makes them."""
    folder, _, name = ref.rpartition("/")
    if not folder or not name:
        raise ValueError(f"table marker {ref!r}: expected FOLDER/NAME, e.g. results/compare/summary")
    run = _run(folder, name, root)
    rerun = run.get("command") or make_command(folder, name)
    if name == FIGURES:
        figures = run.get("figures", {})
        if not figures:
            raise ValueError(f"{folder}: its run wrote no figures ({ref})")
        links = []
        for file, caption in figures.items():
            if not (root / folder / file).is_file():
                raise ValueError(f"{folder}/{file}: figure missing; make it again with `{rerun}`")
            link = Path(os.path.relpath((root / folder / file).resolve(), doc_dir.resolve())).as_posix()
            links.append(f"![{caption}]({link})")
        body = "\n\n".join(links) + "\n"
    else:
        path = root / folder / TABLE_DIR / f"{name}.md"
        if name not in run.get("tables", ()) or not path.is_file():
            have = ", ".join([*run.get("tables", ()), FIGURES])
            raise ValueError(f"{folder}: no table {name!r} (it has: {have}); make it with `{rerun}`")
        body = path.read_text()
        body = body if body.endswith("\n") else body + "\n"
    # the blank line after the table ends it before the end marker in every Markdown renderer
    return f"{provenance_line(run)}\n\n{body}\n"


def regenerate(
    text: str, root: Path, doc_dir: Path, source: str = "document", only: tuple[str, ...] = ()
) -> tuple[str, list[str]]:
    """``text`` with every marked block rendered anew (:func:`render`), or only those of the results
    folders ``only``, and the refs of the blocks that changed. ``ValueError`` for a marker without
    its end before the next marker (``source:line``), and for a folder of ``only`` that no marker names."""
    blocks = list(_BLOCK.finditer(text))
    opened = [m.start() for m in _OPEN.finditer(text)]
    inside = {m.start("open") for m in blocks}
    for start in opened:
        if start not in inside:
            line = text.count("\n", 0, start) + 1
            raise ValueError(f"{source}:{line}: table marker without its <!-- end table -->")
    folder = lambda m: Path(m.group("ref").rpartition("/")[0])
    wanted = {Path(f) for f in only}
    named = {folder(m) for m in blocks}
    if wanted - named:
        missing = ", ".join(sorted(str(f) for f in wanted - named))
        raise ValueError(f"--only: {source} has no table of {missing} (it has: {', '.join(sorted(map(str, named)))})")
    changed, out, last = [], [], 0
    for m in blocks:
        if wanted and folder(m) not in wanted:
            continue  # left as it stands
        body = render(m.group("ref"), root, doc_dir)
        if body != m.group("body"):
            changed.append(m.group("ref"))
        out += [text[last : m.start("body")], body]
        last = m.end("body")
    out.append(text[last:])
    return "".join(out), changed


def update(doc: Path, root: Path | None = None, check: bool = False, only: tuple[str, ...] = ()) -> list[str]:
    """Regenerate every marked block of the Markdown file ``doc`` in place (``check``: leave it as it
    is), or only the blocks of the results folders ``only``; paths in the markers are relative to
    ``root`` (default: the working directory). Returns the refs of the blocks that changed (with
    ``check``: that are stale)."""
    doc = Path(doc)
    if not doc.is_file():
        raise ValueError(f"{doc}: document not found")
    text = doc.read_text()
    new, changed = regenerate(text, Path.cwd() if root is None else Path(root), doc.resolve().parent, str(doc), only)
    if not check and new != text:
        doc.write_text(new)
    return changed
