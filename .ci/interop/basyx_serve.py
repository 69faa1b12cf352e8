"""Serve an AAS JSON file with the Eclipse BaSyx Python SDK's own HTTP server (run with the
python of a virtual environment that holds basyx-python-sdk 1.2.1).

    python basyx_serve.py FILE.json PORT      # the API under /api/v3.0
"""

import sys

from basyx.aas.adapter import aasx
from basyx.aas.adapter.http import WSGIApp
from basyx.aas.adapter.json import read_aas_json_file
from werkzeug.serving import run_simple

path, port = sys.argv[1], int(sys.argv[2])
with open(path, encoding="utf-8") as f:
    store = read_aas_json_file(f, failsafe=False)  # strict: our export must load as it is
print(f"basyx-python-sdk server: {len(store)} objects from {path}", flush=True)
run_simple("127.0.0.1", port, WSGIApp(store, aasx.DictSupplementaryFileContainer()),
           threaded=True)
