"""The training stage: datasets over a pourgen dataset index, the paper's three
networks (cnn, mfcnn, lstm), training loops, precision-recall with slack, and plots.

Needs the ``train`` extra (torch). ``import pourgen`` never imports this package.
"""
