//! dasr-nn (being written)
