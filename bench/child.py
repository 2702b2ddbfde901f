"""Fresh-interpreter runs for the bench scripts: each measurement starts from a clean process."""
import json
import subprocess
import sys


def json_child(script, *args, env=None):
    """Run ``python script *args`` (with ``env``); return the JSON of its last stdout line."""
    out = subprocess.run([sys.executable, script, *args], check=True, capture_output=True,
                         text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])
