"""Policies and algorithms. Imports torch, never zenoh: everything here runs on tensors alone."""
