"""The learned adversarial person (issue 11): its reward and the plausibility report that
keeps it a pedestrian. Training is not built yet (see the README's "Known limits")."""
