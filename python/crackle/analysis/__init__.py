"""Layer 5: crack-network statistics (from results and from images), reports and plots."""
