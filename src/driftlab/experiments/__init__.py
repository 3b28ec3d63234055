"""The thesis's experiments, composed from learners, noise models and plants."""
