//! `rtmaster-ethercat`: EtherCAT on a real wire (docs/ethercat.md).
//!
//! - [`wire`]: Ethernet/EtherCAT frames and datagrams, parsed and built in place;
//! - [`regs`], [`sii`]: the ESC register map ethercrab 0.7 uses, SII EEPROM images;
//! - [`coe`]: the object dictionary and SDO server behind each ESC's mailbox;
//! - [`esc`], [`line`]: a software ESC (datagrams, working counters, AL, SII, SMs, FMMUs) and a
//!   line of them, which the segment process and the in-process loopback run;
//! - [`pdo`], [`device`]: the CiA 402 CST process data, each joint's identity and SII;
//! - [`clock`], [`pdu`]: ethercrab driven from our own TX/RX loop and executor;
//! - [`setup`]: the master's CoE steps in PRE-OP (identity, PDO assignment and mapping);
//! - [`raw`], [`loopback`]: the two wires (AF_PACKET socket, in-process line).

pub mod clock;
pub mod coe;
pub mod device;
pub mod esc;
pub mod line;
pub mod loopback;
pub mod pdo;
pub mod pdu;
pub mod raw;
pub mod regs;
pub mod setup;
pub mod sii;
pub mod wire;
