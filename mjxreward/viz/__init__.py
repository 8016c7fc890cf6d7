"""Figures: ``plots`` (learning curves, paths, reward terms, survival curves, diagnoses;
matplotlib, no display needed). Pure host-side plotting on top of the rewards, so the
runner and the experiments may draw with it; videos are in :mod:`mjxreward.video`."""
