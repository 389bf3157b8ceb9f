"""The runs of one case of validate_triaxial.sh: a folder DIR with one subfolder per run, each holding
the run's result.json (and, for a triaxial run, its samples). Shared by the scripts that tabulate a
case (rotation_coefficient.py, porosity_table.py, cycle_modulus.py). Python 3 standard library only.
"""
import glob
import json
import os


def results(directory):
    """(run name, run folder, result.json's content) of every DIR/<run>/result.json, by run name."""
    for path in sorted(glob.glob(os.path.join(directory, "*", "result.json"))):
        with open(path) as f:
            yield os.path.basename(os.path.dirname(path)), os.path.dirname(path), json.load(f)
