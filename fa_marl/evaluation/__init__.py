"""Evaluation utilities: follow-ahead metrics and their aggregation."""
