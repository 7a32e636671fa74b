"""The training stage: datasets over a pourgen dataset index, the paper's three
networks (cnn, mfcnn, lstm), training loops, precision-recall with slack, and plots.

Needs the ``train`` extra (torch). ``import pourgen`` never imports this package.
"""

import os

# OpenMP threads that spin while waiting make torch on a few shared cores tens of times
# slower (measured: a ReLU backward at 32 ms instead of 0.3 ms with 2 threads on 2 busy
# cores). Passive waiting costs nothing measurable; it only takes effect if set before
# torch is first imported, and a value set by the user wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
