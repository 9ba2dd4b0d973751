"""The docs stay true to the code and to each other: docs/node.md's parameter table is the one
ros/parameters.py generates, the README stays short enough to read in ten minutes, and
every relative link in README.md and docs/*.md points at a file (and heading) that
exists."""
import glob
import os
import re

from conftest import ROOT, ros_import

README = os.path.join(ROOT, "README.md")
NODE_DOC = os.path.join(ROOT, "docs", "node.md")
README_MAX_LINES = 220

LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", re.M)


def doc_files():
    return [README] + sorted(glob.glob(os.path.join(ROOT, "docs", "*.md")))


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


def anchor(heading):
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = heading.strip().lower().replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path):
    text = FENCE.sub("", read(path))
    return {anchor(h) for h in HEADING.findall(text)}


def broken_links(path, text=None):
    """(link, why) for every relative link of the Markdown file ``path`` (or of ``text``,
    read as if it were that file) whose file, or heading in it, does not exist. Links in
    code are not links; absolute URLs and mail addresses are not checked."""
    if text is None:
        text = read(path)
    text = INLINE_CODE.sub("", FENCE.sub("", text))
    here = os.path.dirname(path)
    bad = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):     # http:, https:, mailto:
            continue
        file_part, _, fragment = target.partition("#")
        dest = os.path.normpath(os.path.join(here, file_part)) if file_part else path
        if not os.path.exists(dest):
            bad.append((target, "no such file"))
        elif fragment and dest.endswith(".md") and fragment not in anchors(dest):
            bad.append((target, f"no heading '#{fragment}' in {os.path.relpath(dest, ROOT)}"))
    return bad


def test_node_doc_parameter_table_is_generated_from_the_parameter_table():
    ros_import("rcl_interfaces.msg")
    from ros2_residual_ik.ros import parameters

    text = read(NODE_DOC)
    block = re.search(r"<!-- parameters:begin -->\n(.*?)\n?<!-- parameters:end -->", text,
                      re.S)
    assert block, "docs/node.md lacks the parameters:begin/end markers"
    assert block.group(1).strip() == parameters.markdown_table().strip(), (
        "docs/node.md's parameter table is stale: paste the output of "
        "`python -m ros2_residual_ik.ros.parameters`")
    for spec in parameters.SPECS.values():       # every declared parameter has a row
        assert f"| `{spec.name}` |" in block.group(1)
    assert "<!-- parameters:begin -->" not in read(README), \
        "the parameter table lives in docs/node.md, not in the README"


def test_readme_stays_short():
    lines = read(README).count("\n")
    assert lines <= README_MAX_LINES, (
        f"README.md has {lines} lines; keep it at most {README_MAX_LINES} and move the "
        "details into docs/")


def test_every_relative_link_points_at_an_existing_file():
    bad = {os.path.relpath(p, ROOT): broken_links(p) for p in doc_files()}
    bad = {p: links for p, links in bad.items() if links}
    assert not bad, f"broken links: {bad}"


def test_the_link_check_finds_what_is_broken():
    """The check above can fail: a missing file, a missing heading and a link out of the
    tree are found, while code, URLs and good links are left alone."""
    text = ("[ok](docs/node.md) [ok](docs/node.md#error-codes) [url](https://example.org/x)\n"
            "`[in code](nowhere.md)`\n```\n[fenced](nowhere.md)\n```\n"
            "[gone](docs/no-such-page.md) [heading](docs/node.md#no-such-heading) "
            "[out](../../outside.md) ![img](docs/missing.png)\n")
    found = [target for target, _ in broken_links(README, text)]
    assert found == ["docs/no-such-page.md", "docs/node.md#no-such-heading",
                     "../../outside.md", "docs/missing.png"]
