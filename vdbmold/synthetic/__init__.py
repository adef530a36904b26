"""Shapes and scans the project makes itself: primitives for tests, simulated range scans."""
