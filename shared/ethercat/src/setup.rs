//! The master's CoE steps in PRE-OP, between ethercrab's `init_single_group` (which configured
//! the mailbox SyncManagers in INIT) and `into_pre_op_pdi` (which sizes the process data by
//! reading 0x1C12/0x1C13 and the mapping objects itself): what an IgH or SOEM user expects of a
//! master on a CoE drive.
//!
//! 1. the identity object 0x1018:01-04, checked by the caller against the configuration (in
//!    addition to the SII's);
//! 2. the PDO assignment 0x1C12/0x1C13 written if the configuration names one (subindex 0 = 0,
//!    the PDOs, then their number: ETG.1000.6 §5.6.7.4), and read back either way;
//! 3. each assigned PDO's mapping, from which the process-data layout follows
//!    ([`PdoLayout`]: where each object sits, whether the echo pair is there);
//! 4. modes of operation 0x6060 = 10 (CST) over SDO when no RxPDO maps it;
//! 5. the device name 0x1008 (a normal upload: more than 4 bytes), for the start-up report.
//!
//! Mailbox traffic happens only here, before the cyclic loop starts (docs/ethercat.md).

use crate::pdo::PdoLayout;
use crate::sii::{PdoEntry, SiiIdentity};
use core::ops::Deref;
use ethercrab::error::{Error, MailboxError};
use ethercrab::{MainDevice, SubDevice, SubDeviceRef};

/// CiA 402 modes of operation: cyclic synchronous torque.
pub const MODE_CST: i8 = 10;
/// Most PDOs per assignment and entries per PDO read back.
pub const MAX_PDOS: usize = 4;
const MAX_ENTRIES: usize = 32;

/// What the configuration asks to assign (empty: keep the device's).
#[derive(Debug, Clone, Copy, Default)]
pub struct Assignment<'a> {
    pub rx: &'a [u16],
    pub tx: &'a [u16],
}

/// What one CoE device reported.
#[derive(Debug, Clone)]
pub struct CoeSetup {
    pub identity: SiiIdentity,
    pub rx_pdos: Vec<u16>,
    pub tx_pdos: Vec<u16>,
    pub layout: PdoLayout,
    pub device_name: String,
    /// 0x6060 was written over SDO (no RxPDO maps it).
    pub mode_by_sdo: bool,
}

/// Why it failed.
#[derive(Debug)]
pub enum SetupError {
    /// The device has no mailbox (its SII declares none): the caller falls back to the SII.
    NoMailbox,
    /// A step failed; the message names the object.
    Failed(String),
}

fn at(what: String) -> impl FnOnce(Error) -> SetupError {
    move |e| match e {
        Error::Mailbox(MailboxError::NoReadMailbox | MailboxError::NoWriteMailbox) => {
            SetupError::NoMailbox
        }
        e => SetupError::Failed(format!("{what}: {e}")),
    }
}

/// The mapped entries of `pdo` (sub 0 = their number, then index:sub:bits each).
async fn mapping<S: Deref<Target = SubDevice>>(
    sd: &SubDeviceRef<'_, S>,
    pdo: u16,
) -> Result<Vec<PdoEntry>, SetupError> {
    let v = sd
        .sdo_read_array::<u32, MAX_ENTRIES>(pdo)
        .await
        .map_err(at(format!("CoE read of the mapping 0x{pdo:04X}")))?;
    Ok(v.iter().map(|&x| crate::coe::mapping_entry(x)).collect())
}

/// Assign (if asked) and read back one direction's PDOs: `index` 0x1C12 or 0x1C13.
async fn assignment<S: Deref<Target = SubDevice>>(
    sd: &SubDeviceRef<'_, S>,
    index: u16,
    want: &[u16],
) -> Result<(Vec<u16>, Vec<PdoEntry>), SetupError> {
    if !want.is_empty() {
        sd.sdo_write_array(index, want).await.map_err(at(format!(
            "CoE PDO assignment 0x{index:04X} = {want:04X?}"
        )))?;
    }
    let got: Vec<u16> = sd
        .sdo_read_array::<u16, MAX_PDOS>(index)
        .await
        .map_err(at(format!("CoE read of the PDO assignment 0x{index:04X}")))?
        .to_vec();
    if !want.is_empty() && got != want {
        return Err(SetupError::Failed(format!(
            "PDO assignment 0x{index:04X} reads back {got:04X?} after {want:04X?} was written"
        )));
    }
    let mut entries = Vec::new();
    for &pdo in &got {
        entries.extend(mapping(sd, pdo).await?);
    }
    Ok((got, entries))
}

/// Steps 1-5 on one SubDevice in PRE-OP.
pub async fn configure<S: Deref<Target = SubDevice>>(
    sd: &SubDeviceRef<'_, S>,
    assign: Assignment<'_>,
) -> Result<CoeSetup, SetupError> {
    let mut id = [0u32; 4];
    for (sub, v) in (1u8..).zip(id.iter_mut()) {
        *v = sd
            .sdo_read::<u32>(0x1018, sub)
            .await
            .map_err(at(format!("CoE read of the identity 0x1018:{sub:02}")))?;
    }
    let (rx_pdos, rx) = assignment(sd, 0x1C12, assign.rx).await?;
    let (tx_pdos, tx) = assignment(sd, 0x1C13, assign.tx).await?;
    let layout = PdoLayout::new(&rx, &tx).map_err(|e| {
        SetupError::Failed(format!(
            "PDOs {rx_pdos:04X?} / {tx_pdos:04X?} do not carry the CST layout: {e}"
        ))
    })?;
    let mode_by_sdo = layout.modes_of_operation.is_none();
    if mode_by_sdo {
        sd.sdo_write(0x6060, 0, MODE_CST).await.map_err(at(
            "CoE write of modes of operation 0x6060 = 10 (CST)".into(),
        ))?;
    }
    let device_name = sd
        .sdo_read::<heapless::String<100>>(0x1008, 0)
        .await
        .map_err(at("CoE read of the device name 0x1008".into()))?
        .to_string();
    Ok(CoeSetup {
        identity: SiiIdentity {
            vendor_id: id[0],
            product_code: id[1],
            revision: id[2],
            serial: id[3],
        },
        rx_pdos,
        tx_pdos,
        layout,
        device_name,
        mode_by_sdo,
    })
}

/// The layout of a device without CoE, from the PDO categories of its SII (the PDOs assigned to
/// its process-data SyncManagers, as ethercrab sizes them).
pub async fn sii_layout<S: Deref<Target = SubDevice>>(
    sd: &SubDeviceRef<'_, S>,
    md: &MainDevice<'_>,
) -> Result<PdoLayout, String> {
    let size = sd
        .eeprom_size(md)
        .await
        .map_err(|e| format!("SII size: {e}"))?;
    let mut image = vec![0u8; size.min(usize::from(u16::MAX))];
    sd.eeprom_read_raw(md, 0, &mut image)
        .await
        .map_err(|e| format!("SII read: {e}"))?;
    let (rx, tx) = crate::sii::assigned_pdo_entries(&image);
    PdoLayout::new(&rx, &tx).map_err(|e| format!("its SII's PDOs do not carry the CST layout: {e}"))
}
