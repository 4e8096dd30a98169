"""Repository contracts: CI runs the README's test command verbatim; generated docs are current."""
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _readme_commands():
    text = open(os.path.join(ROOT, "README.md")).read()
    quick = text[text.index("## Quick start"):text.index("## Command line")]
    return re.findall(r"```bash\n(.+?)\n```", quick)


def test_quick_start_is_two_commands_and_ci_runs_the_test_one_verbatim():
    commands = _readme_commands()
    assert len(commands) == 2
    assert commands[0].startswith("python3 -m pip install . && warpdld run default")
    ci = open(os.path.join(ROOT, ".ci", "run")).read().splitlines()
    assert commands[1] in ci


def test_readme_references_are_current():
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "scene_reference.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_bad_inputs_table_is_current_and_every_case_keeps_the_contract():
    """Each of docs/bad_inputs.md's cases runs through ``python -m warpdld`` (this checkout): exit 2, one
    line on stderr, nothing on stdout, nothing left behind; and the table holds the lines printed now."""
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "bad_inputs_table.py"), "--check"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
