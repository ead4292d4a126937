/* Publishes rehab::msg::DeviceState with Eclipse Cyclone DDS on domain 0,
 * from types idlc generated out of the platform's own IDL: the other half of
 * the RTPS interoperability test (Fast DDS subscribes in test_interop.cpp).
 * usage: cyclone_publisher DEVICE_ID COUNT */
#include <stdlib.h>

#include "cyclone_device_state.h"

int main(int argc, char** argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: %s DEVICE_ID COUNT\n", argv[0]);
    return 2;
  }
  const int count = atoi(argv[2]);
  dds_entity_t participant;
  const dds_entity_t topic = device_state_topic("cyclone_publisher", &participant);
  if (topic < 0) return 1;
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, 256);
  /* The platform's device_state readers require a 1 s liveliness lease. */
  dds_qset_liveliness(qos, DDS_LIVELINESS_AUTOMATIC, DDS_SECS(1));
  dds_entity_t writer = dds_create_writer(participant, topic, qos, NULL);
  dds_delete_qos(qos);
  if (writer < 0) {
    fprintf(stderr, "cyclone_publisher: cannot create writer: %s\n", dds_strretcode(-writer));
    return 1;
  }
  /* Wait (up to 10 s) for the Fast DDS reader to match. */
  dds_set_status_mask(writer, DDS_PUBLICATION_MATCHED_STATUS);
  for (int i = 0; i < 1000; ++i) {
    dds_publication_matched_status_t st;
    dds_get_publication_matched_status(writer, &st);
    if (st.current_count > 0) break;
    dds_sleepfor(DDS_MSECS(10));
  }
  rehab_msg_DeviceState s;
  for (int i = 1; i <= count; ++i) {
    fill_device_state(&s, argv[1], (uint64_t)i);
    dds_write(writer, &s);
    dds_sleepfor(DDS_MSECS(2));
  }
  dds_sleepfor(DDS_MSECS(500)); /* let reliable delivery finish */
  dds_delete(participant);
  return 0;
}
