//! Process data (RxPDO/TxPDO frames), service names, the EtherCAT AL and CiA 402 state machines, the mailbox.
