/* Subscribes to rehab::msg::DeviceState with Eclipse Cyclone DDS on domain 0,
 * from types idlc generated out of the platform's own IDL: Cyclone's side of
 * the interoperability test in the other direction (Fast DDS publishes in
 * test_interop.cpp, with the key hash in every DATA's inline QoS, patch 0025).
 * Takes samples of DEVICE_ID until sequence number COUNT or TIMEOUT_S; checks
 * each sample's fields; prints what it received.
 * usage: cyclone_subscriber DEVICE_ID COUNT TIMEOUT_S
 * exit: 0 all of 1..COUNT in order with the expected fields, 1 otherwise. */
#include <stdlib.h>

#include "cyclone_device_state.h"

#define BATCH 16

int main(int argc, char** argv) {
  if (argc != 4) {
    fprintf(stderr, "usage: %s DEVICE_ID COUNT TIMEOUT_S\n", argv[0]);
    return 2;
  }
  const int count = atoi(argv[2]);
  const dds_time_t end = dds_time() + DDS_SECS(atoi(argv[3]));
  dds_entity_t participant;
  const dds_entity_t topic = device_state_topic("cyclone_subscriber", &participant);
  if (topic < 0) return 1;
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(qos, DDS_HISTORY_KEEP_ALL, 0);
  dds_entity_t reader = dds_create_reader(participant, topic, qos, NULL);
  dds_delete_qos(qos);
  if (reader < 0) {
    fprintf(stderr, "cyclone_subscriber: cannot create reader: %s\n", dds_strretcode(-reader));
    return 1;
  }
  /* A volatile Cyclone reader takes only what is written after it matched
   * the writer: say when it has, so that the publisher starts then. */
  dds_set_status_mask(reader, DDS_SUBSCRIPTION_MATCHED_STATUS);
  for (;;) {
    dds_subscription_matched_status_t st;
    dds_get_subscription_matched_status(reader, &st);
    if (st.current_count > 0) break;
    if (dds_time() >= end) {
      printf("cyclone_subscriber: no writer matched\n");
      dds_delete(participant);
      return 1;
    }
    dds_sleepfor(DDS_MSECS(10));
  }
  printf("cyclone_subscriber: matched\n");
  fflush(stdout);

  void* samples[BATCH] = {0};
  dds_sample_info_t infos[BATCH];
  int received = 0, out_of_order = 0, wrong = 0;
  uint64_t last = 0;
  while (last < (uint64_t)count && dds_time() < end) {
    const int n = dds_take(reader, samples, infos, BATCH, BATCH);
    if (n <= 0) {
      dds_sleepfor(DDS_MSECS(5));
      continue;
    }
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      const rehab_msg_DeviceState* s = samples[i];
      ++received;
      if (s->sequence_number != last + 1) ++out_of_order;
      if (!device_state_as_filled(s, argv[1])) ++wrong;
      last = s->sequence_number;
    }
    dds_return_loan(reader, samples, n);
  }
  printf("cyclone_subscriber: received %d, last sequence %llu, out of order %d, wrong fields %d\n", received,
         (unsigned long long)last, out_of_order, wrong);
  dds_delete(participant);
  return (last == (uint64_t)count && received == count && out_of_order == 0 && wrong == 0) ? 0 : 1;
}
