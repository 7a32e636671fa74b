"""Each way of breaking the lstm's recurrence named in issue 14, applied to the source
for a moment: the test meant to catch it must then fail. From the repository root:

    python tests/train/check_mutations.py

Every file is restored afterwards. Exit status 1 if a mutation goes unnoticed.
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LOOP = "tests/train/test_train_loop.py::"
# name: (file, original text, mutated text, the test that must fail)
MUTATIONS = {
    "previous prediction zeroed in the training data": (
        "train/loop.py",
        "return criterion(logits, y), ((state[0].detach(), state[1].detach()), prev.detach())",
        "return criterion(logits, y), ((state[0].detach(), state[1].detach()), prev.detach() * 0)",
        LOOP + "test_lstm_trains_on_its_own_carried_predictions"),
    "feedback cut in the model (the branch reads zeros)": (
        "train/models.py",
        "            r = self.rec(prev)  # (B, R, h, w)",
        "            r = self.rec(torch.zeros_like(prev))  # (B, R, h, w)",
        "tests/train/test_train_models.py"),
    "feedback cut in the model (the prediction not passed on)": (
        "train/models.py",
        "            prev = torch.sigmoid(out)\n",
        "            pass\n",
        "tests/train/test_train_models.py"),
    "the training loop ignoring the carried state and prediction": (
        "train/loop.py",
        "            loss, carry[g] = recurrent_loss(self.net, batch, carry[g], self.criterion, self.where.device)",
        "            loss, carry[g] = recurrent_loss(self.net, batch, None, self.criterion, self.where.device)",
        LOOP + "test_lstm_trains_on_its_own_carried_predictions"),
    "the state reset per evaluation chunk": (
        "train/predict.py",
        "            out, state, prev = model(x[None], prev, state, return_state=True)",
        "            out, state, prev = model(x[None], None, None, return_state=True)",
        LOOP + "test_evaluation_carries_the_lstm_state_through_a_sequence"),
    "memory removed from the model (state and prediction zeroed at every step)": (
        "train/models.py",
        "            r = self.rec(prev)  # (B, R, h, w)\n"
        "            state = self.cell(torch.cat([feats[:, step], r], dim=1), state)",
        "            r = self.rec(torch.zeros_like(prev))\n"
        "            state = self.cell(torch.cat([feats[:, step], r], dim=1), self.zero_state(feats[:, step]))",
        "tests/train/test_train_learning.py::test_tracking_networks_beat_trivial_baselines"),
    "every other frame scored": (
        "train/scoring.py",
        "        for k, prob, truth, x in predict_sequence(model, s, store, reset=reset):\n",
        "        for k, prob, truth, x in predict_sequence(model, s, store, reset=reset):\n"
        "            if k % 2:\n                continue\n",
        LOOP + "test_lstm_from_crop_cnn_and_evaluation_outputs"),
}


def main() -> int:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    missed = 0
    for name, (rel, old, new, test) in MUTATIONS.items():
        path = ROOT / rel
        original = path.read_text()
        if original.count(old) != 1:
            print(f"{name}: the text to mutate is no longer in {rel}; update this script")
            missed += 1
            continue
        path.write_text(original.replace(old, new))
        try:
            run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", test], cwd=ROOT, env=env,
                                 capture_output=True, text=True)
        finally:
            path.write_text(original)
        failed = [line for line in run.stdout.splitlines() if line.startswith("FAILED")]
        missed += run.returncode == 0
        print(f"{name}: {'caught by ' + failed[0][7:] if run.returncode else 'NOT CAUGHT'}", flush=True)
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
