//! The MCAP logger thread: drains the record queues, encodes CDR, writes, flushes, rotates.
