//! Controllers: TDC, paper eq. (9)/(12), and ST-TDC, eq. (12) with the gain law (18).
