"""Algorithms: motion predictors and learning agents for follow-ahead navigation."""
