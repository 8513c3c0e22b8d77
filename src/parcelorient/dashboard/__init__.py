"""The live web dashboard of `parcelorient run`: camera views, tables, line health, regions of interest."""
